"""Cars: their state along a path, how two cars' paths make them interact, and their Box2D bodies."""
