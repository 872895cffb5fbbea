"""Runs recorded for the Rerun viewer (`--rerun OUT.rrd`, `--rerun-connect`): the recording's
fixed layout and what one pair shows (`layout`), and the recording itself, to a file written
whole or to a running viewer (`recording`).  rerun-sdk is the optional `viewer` extra."""
