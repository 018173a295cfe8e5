"""Robot model (leg kinematics, gait), Pololu servo protocols and the Bluetooth-serial bridge node."""
