# Static description of the grid a daemon serves. Published latched (reliable + transient local)
# so that late joiners get it. Element orders are grid2op's.
builtin_interfaces/Time stamp
string grid_id
# Contracts the daemon's model was built for (observation spec hash, action table hash).
string obs_spec_hash
string action_table_hash
uint32 n_sub
uint32 n_line
uint32 n_gen
uint32 n_load
uint32 dim_topo
string[] sub_names
string[] line_names
string[] gen_names
string[] load_names
# Substation of each element, and its position in topo_vect.
int32[] line_or_sub
int32[] line_ex_sub
int32[] gen_sub
int32[] load_sub
int32[] line_or_pos
int32[] line_ex_pos
int32[] gen_pos
int32[] load_pos
# Thermal limit of each line (A, origin side).
float64[] thermal_limits
float64[] gen_pmin
float64[] gen_pmax
float64[] gen_max_ramp_up
float64[] gen_max_ramp_down
bool[] gen_redispatchable
# Lines the adversary may attack (indices into line_names).
int32[] attackable_lines
# Storage units (the length of GridAction.set_storage, GridTelemetry.storage_charge and
# storage_power; 0 on grids without storage).
uint32 n_storage
# Per generator: renewable (the only ones GridAction.curtail may limit).
bool[] gen_renewable
