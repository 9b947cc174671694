# A route on a real SLAM map (Willow Garage, 0.1 m cells, walls mostly "unknown" cells).
name: willow_lobby
map: ../maps/willow/willow-2010-02-18-0.10.yaml
human_start: [20.0, 20.0, 0.0]
goal: [26.0, 20.0]
