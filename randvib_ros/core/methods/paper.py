"""
The 'paper' method: Eq. 19 exactly as printed.

The component's absolute acceleration is obtained from delta through the component's own
spring and dashpot, -(omega_c^2 + 2 i zeta omega omega_c) delta, and the mounting-point
acceleration from Eq. 24 (hence Eq. 26). The dashpot 2 zeta omega_c m_c is not the damping
that uniform modal damping puts between the component and its mount, so this differs from
'modal' by 0.2-0.6 % on the paper's cases and more for heavy, soft-mounted components.
"""

from randvib_ros.core.methods.modal import CoupledModalMethod

METHOD = CoupledModalMethod('paper', 'Eq. 19 as printed', as_printed=True)
