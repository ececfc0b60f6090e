"""The MuJoCo plant the supervisor is judged on: simulation, wheel control, rendering."""
