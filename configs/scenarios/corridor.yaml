name: corridor
map: corridor_map.yaml
human_start:
- 2.0
- 1.75
- 0.0
goal:
- 12.0
- 1.75
