"""The LET-VIC model: pillar encoders per side, shared 2-D trunk, cooperative BEV encoder, track decoder."""
