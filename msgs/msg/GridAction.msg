# A grid action. Vectors are either empty (no change) or full length in GridInfo's orders.
uint8 KIND_DO_NOTHING=0
uint8 KIND_TOPOLOGY=1
uint8 KIND_RECONNECT=2
uint8 KIND_REDISPATCH=3
uint8 KIND_STORAGE=4
uint8 KIND_CURTAIL=5
uint8 kind
# Index in the model's action table (-1 when the action is not a table entry).
int32 table_index
string description
# Busbar per topo_vect position: 0 unchanged, 1 or 2, -1 disconnect.
int32[] set_bus
# Per line: 0 unchanged, 1 reconnect, -1 disconnect.
int32[] set_line_status
# Per generator, MW.
float64[] redispatch
# Per storage unit, MW asked of it this step (grid2op's set_storage: + charges, - discharges);
# 0 = no setpoint.
float64[] set_storage
# Per generator, curtailment limit as a ratio of Pmax in [0, 1] (grid2op's curtail; 1 lifts the
# limit); -1 = unchanged. Only renewable generators may be curtailed.
float64[] curtail
# The same action as a grid2op action dict (JSON).
string grid2op_json
