"""The Skelex 360 device model: co-rotational beam (`beam`), closed chain (`skelex`),
support profile (`profile`), and the hinge chain that stands in for the beam in MuJoCo
(`chain`, `chain_fit`, `chain_deflection`).

Pure numerics (numpy, scipy); no MuJoCo. The package imports none of its modules:
import them by name, so that a module that needs one (the command's parser its
`search`) does not load SciPy's optimisers with the others.
"""
