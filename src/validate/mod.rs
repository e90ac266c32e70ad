//! Verification cases with numbers to check (MODEL.md §10): the hydrostatic
//! tank and the dam break against Martin & Moyce (1952). Each runs the same
//! solver as `mpsdf run` and reduces the result to a report; the pure
//! analysis functions are unit-tested on their own.

pub mod dam_break;
pub mod still_water;
