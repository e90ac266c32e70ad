//! Verification cases with numbers to check (MODEL.md §10): the hydrostatic
//! tank, the dam break against Martin & Moyce (1952), and steady uniform
//! debris flow against the profiles of §5.5. Each runs the same
//! solver as `mpsdf run` and reduces the result to a report; the pure
//! analysis functions are unit-tested on their own.

pub mod dam_break;
pub mod still_water;
pub mod uniform_flow;
