"""The Franka Panda in MuJoCo, and the manipulability of serial arms."""
