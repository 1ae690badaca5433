//! The L2RPN environment: grid2op's rules (`docs/spec/grid2op-case14-semantics.md`) on top of
//! the power flow. `chronics` reads scenario tables, `scenario` holds one in memory, `layout` is
//! grid2op's topo_vect, `action` parses and checks agent actions, `redispatch` balances dispatch, `action_table` is the discrete action set of agents (`table_selection` reduces it by simulation, `stored_tables` holds the stored reduced ones),
//! `encoding` the observation vector,
//! `opponent` trips lines (`weighted_opponent`: grid2op's WeightedRandomOpponent, `geometric_opponent`: its GeometricOpponent, `multi_area_opponent`: its GeometricOpponentMultiArea), `dataset_params` reads a dataset's game parameters, `rules` limits what one action may affect (whole grid or per area), `reward` scores steps, `split` fixes the train/validation/test episodes (`chronics_manifest` holds the row counts it may trust), `generator` derives new scenarios, and `environment` runs the step loop.

pub mod action;
pub mod action_table;
pub mod chronics;
pub mod chronics_manifest;
pub mod dataset_params;
pub mod dispatch_split;
pub mod encoding;
pub mod environment;
pub mod generator;
pub mod geometric_opponent;
pub mod layout;
pub mod multi_area_opponent;
pub mod opponent;
pub mod redispatch;
pub mod reward;
pub mod rules;
pub mod scenario;
pub mod slsqp;
pub mod split;
pub mod stored_tables;
pub mod table_selection;
pub mod weighted_opponent;

pub use action::{Action, ActionError};
pub use environment::{Env, EnvError, Observation, Parameters, StepInfo, StepResult};
pub use layout::TopoLayout;
