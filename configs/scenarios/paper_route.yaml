name: paper_route
map: paper_route_map.yaml
human_start:
- 2.0
- 3.0
- 0.0
goal:
- 12.5
- 16.0
