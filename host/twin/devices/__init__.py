"""Models of the devices on the board's buses: the AGM01's FXOS8700CQ and FXAS21002C (I2C), the
Roboteq HDC2450 (UART3) and the HC-06 (UART4), and the wheel encoders."""
