// The aligner is a class template (aligner.hpp); this unit checks that the header stands alone.
#include "fusion/aligner.hpp"
