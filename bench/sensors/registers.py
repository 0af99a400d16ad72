"""The IMU parts' register facts from their datasheets: sensitivity per full-scale setting.

Their own module so that both the IMU model (bench.sensors.imu, which scales by them) and the
range table (bench.sensors.ranges, whose full-scale choices are their keys) read one source
without importing each other.
"""

# LSM6DSO datasheet, Table 2 (mechanical characteristics): sensitivity per full-scale setting.
GYRO_MDPS_PER_LSB = {125: 4.375, 250: 8.75, 500: 17.5, 1000: 35.0, 2000: 70.0}
ACCEL_MG_PER_LSB = {2: 0.061, 4: 0.122, 8: 0.244, 16: 0.488}
TEMP_LSB_PER_C = 256.0  # LSM6DSO Table 4; output 0 at 25 °C
TEMP_ZERO_C = 25.0
# LIS3MDL datasheet, Table 3: sensitivity per full-scale setting.
MAG_LSB_PER_GAUSS = {4: 6842.0, 8: 3421.0, 12: 2281.0, 16: 1711.0}
