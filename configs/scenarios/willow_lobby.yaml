# A route on a real SLAM map (Willow Garage office, 0.1 m cells, walls mostly "unknown" cells).
name: willow_lobby
map: ../maps/willow/willow-2010-02-18-0.10.yaml
human_start: [27.45, 15.85, 3.1]
goal: [19.45, 23.45]
