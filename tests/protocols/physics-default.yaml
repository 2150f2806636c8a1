# The built-in simulated rig, as a variant of the coverage ensembles.
{}
