# 5 m/s steady wind from the north-east (blowing towards south-west) plus Dryden-like gusts.
# Use: load_vehicle_config(wind_path="configs/wind_5ms.yaml")
wind:
  steady_ned_m_s: [-3.5355, -3.5355, 0.0]   # |v| = 5 m/s, from 45 deg
  gust_std_ned_m_s: [1.0, 1.0, 0.5]         # stationary gust std per axis
  gust_length_scale_m: 20.0                 # correlation time = 20 m / 5 m/s = 4 s
  seed: 7
