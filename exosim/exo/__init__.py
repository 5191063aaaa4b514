"""The Skelex 360 device model: co-rotational beam, closed chain, support profile."""
