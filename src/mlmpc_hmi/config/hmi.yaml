# Parameters of the operator screen (the campaign config itself comes in as config_file).
hmi:
  ros__parameters:
    port: 8088              # http://127.0.0.1:PORT/ (bound to 127.0.0.1 only)
    out_dir: ''             # campaign folder: batch_NNN.mcap and summary.json of finished batches
    campaign_id: ''         # show only this campaign's messages ('' = any)
    stale_after_s: 3.0      # a node without /diagnostics for longer is shown down
    poll_ms: 500            # how often the page asks for the state
