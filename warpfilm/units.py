"""Units: the one place where warpfilm converts.

Internal units are **µm, s, pN** (docs/model.md §1). Then:

- 1 Pa = 1 pN/µm² exactly (moduli in Pa need no conversion);
- 1 N/m (spring constant, surface energy) = 10⁶ pN/µm;
- 1 Pa·s·m (= N·s/m, a drag coefficient) = 10⁶ pN·s/µm;
- 1 Pa·s = 1 pN·s/µm²;
- mass unit pN·s²/µm = 10⁻⁶ kg; 1 kg/m³ = 10⁻⁹ pN·s²/µm⁴.

Multiply a value in the named SI unit by the constant to get internal units, divide to go
back: ``units.N_per_m * 5e-2`` is 5·10⁴ pN/µm. The unit labels of the parameters are
``warpfilm.params.LENGTH``, ``TIME`` and ``MODULUS``.
"""

N_per_m = 1.0e6
Pa_s_m = 1.0e6
