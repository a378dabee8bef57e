// fixture of the layer check: a lattice-core file that includes the coupling
#include "coupling_fixture.h"
