name: l_turn
map: l_turn_map.yaml
human_start:
- 2.0
- 1.75
- 0.0
goal:
- 9.25
- 7.5
