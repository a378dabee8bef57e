// fixture of the layer check
#pragma once
