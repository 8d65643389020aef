"""The operator screen: a node that reads the graph and serves a page on 127.0.0.1."""
