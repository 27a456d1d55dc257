// A run's states, as the server names them (regrow.core.wire.RunState; tests/web checks
// that the two lists agree).
export const RUN_STATES = ["queued", "running", "succeeded", "failed", "cancelled"];
// States a user can cancel (the run still has work to do) and retry (it ended short).
export const ACTIVE = ["queued", "running"];
export const RETRYABLE = ["failed", "cancelled"];
