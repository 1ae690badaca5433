//! The L2RPN environment (grid2op's rules on top of the power flow). So far: scenario files.

pub mod chronics;
