# An RTK-class GNSS receiver outdoors (u-blox ZED-F9P / Septentrio mosaic class, a base station
# within a few km, RTK fixed): `sim-bridge firmware-flight --gnss configs/gnss/rtk.yaml`, the
# outdoor counterpart of the motion-capture lab. Figures from the receivers' datasheets.
position_noise_m: 0.015   # 1 sigma per axis (ZED-F9P: 0.01 m + 1 ppm CEP horizontal, about 2x vertical)
rate_hz: 5                # navigation rate with RTK (ZED-F9P: up to 20 Hz for RTK; 5 Hz is the common setting)
latency_s: 0.15           # measurement -> fix on the wire, the receiver's own filtering and the serial link
