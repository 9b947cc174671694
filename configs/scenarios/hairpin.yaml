name: hairpin
map: hairpin_map.yaml
human_start:
- 2.0
- 1.75
- 0.0
goal:
- 4.0
- 4.45
