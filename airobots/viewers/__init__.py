"""Post-flight review: flight logs into Rerun, planned against flown.

- `flight.load_flight(path)`: one pass over an MCAP flight log (`mcap_scan`) into
  arrays per packet type and direction, events, camera frames, attachments.
- `plan.load_plan(flight, planned)`: the plan from the log (a `planned_path.csv`
  attachment, the released WAYPOINTS, an attached mission) or from a mission
  TOML, a CSV of t,x,y,z[,yaw] (NED) or another log.
- `compare.compare_flight(flight, plan)`: time-aligned and cross-track error,
  per-waypoint closest approach, path length, contact-force statistics;
  `plot.plot_comparison` draws them.
- `replay.replay_file(log, out)`: the log as a Rerun recording with a default
  blueprint, bulk data through `rr.send_columns` (`replay_live` for a viewer or
  a loopback server).

The maths lives in `airobots.models.trajectory`, shared with the ground station.
Rerun is imported only here and only by `replay`.
"""
