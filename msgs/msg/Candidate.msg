# One candidate action the daemon simulated on its embedded power flow.
GridAction action
# Policy probability of the action (after masking).
float32 probability
float64 simulated_max_rho
bool simulated_game_over
# Why the simulation failed or what it flagged (illegal, ambiguous, game over reason); empty when clean.
string simulated_exception
