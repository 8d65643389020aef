"""The plant behind OPC UA: a plant server (asyncua) that runs a case study's simulated
plant as a DCS would, and the gateway node that puts it into the graph."""
