"""LIBERO appliance assets as labelled single-view scenes: fetching, MJCF loading, composition."""
