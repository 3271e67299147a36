# One component of an assembly (EvaluateAssembly), with every other component attached.
float64 sigma_g                 # [g] RMS absolute acceleration of the component
float64 alone_sigma_g           # [g] the same with this component alone on the structure
float64 peak_g                  # [g] 3-sigma peak, 3 x sigma_g
float64 expected_peak_g         # [g] expected largest peak over peak_duration_s (Davenport)
float64 peak_duration_s         # [s] duration of that estimate
float64 miles_sigma_g           # [g] Miles' equation estimate (bare mount PSD at f_c)
float64 miles_ratio             # [-] miles_sigma_g / sigma_g
float64 interface_sigma_g       # [g] RMS acceleration of its mounting point, every component attached
float64 alone_interface_sigma_g  # [g] the same with this component alone
float64 bare_sigma_g            # [g] RMS acceleration of its mounting point, bare structure
float64 interface_force_rms_n   # [N] RMS force in its connection, m_c x sigma
float64 component_mass_used     # [kg] component mass after resolving mass_ratio
float64 mass_ratio_used         # [-]
float64[] interface_psd         # [g^2/Hz] acceleration PSD at its mounting point, on frequency_hz
float64[] component_psd         # [g^2/Hz] acceleration PSD of the component, on frequency_hz
