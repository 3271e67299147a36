builtin_interfaces/Time stamp
string model_source
int32 node_id
string direction
string excitation_direction
float64 damping_ratio           # [-]
string method
uint32[] modes_used
float64[] fc_hz                 # [Hz] length n_fc
float64[] mu                    # [-] length n_mu
float64[] component_mass        # [kg] length n_mu
float64[] sigma_g               # [g] row-major n_mu x n_fc
float64[] miles_sigma_g         # [g] row-major n_mu x n_fc
float64[] envelope_sigma_g      # [g] per mu: maximum of sigma over f_c
float64[] envelope_fc_hz        # [Hz] per mu: f_c where the maximum lies
# Companions: components that stay attached while the sweep ran, one value each in the
# same order (empty: none), as the goal gave them.
int32[] companion_node_id             # structure node of each companion
string[] companion_direction          # each companion's direction: x, y or z
float64[] companion_fc_hz             # [Hz] each companion's hard-mounted frequency
float64[] companion_mu                # [-] each companion's mass ratio
float64[] companion_component_mass    # [kg] each companion's mass
