"""The robot agent: one process per robot, bidding, mapping and delivering on the market."""
