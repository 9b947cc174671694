name: doorway
map: doorway_map.yaml
human_start:
- 2.0
- 2.5
- 0.0
goal:
- 8.5
- 4.0
