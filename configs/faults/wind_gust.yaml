# A 1-cosine gust peaking at 4 m/s from the north-east over 3 s.
name: wind_gust
seed: 10
faults:
  - {kind: wind_gust, start_s: 9.0, duration_s: 3.0, peak_ned_m_s: [3.0, 2.5, 0.0]}
