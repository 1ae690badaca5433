# Something that happened to the grid or the scenario.
uint8 SCENARIO_START=0
uint8 SCENARIO_END=1
uint8 ADVERSARY_TRIP=2
uint8 PROTECTION_TRIP=3
uint8 GAME_OVER=4
uint8 ACTION_APPLIED=5
uint8 ACTION_REJECTED=6
builtin_interfaces/Time stamp
string grid_id
uint8 kind
string scenario
uint32 step
# Line concerned (-1 when none) and, for trips, how many steps it stays out.
int32 line
uint32 duration
string detail
