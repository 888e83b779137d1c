//! Simulated world for uibo: terrain, robot, localisation, trials and metrics (in progress).
