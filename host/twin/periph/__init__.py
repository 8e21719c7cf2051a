"""Register-level models of the MK64FN1M0VLL12 peripherals the K64F image uses, one per module.
Register facts cite the K64 Sub-Family Reference Manual, K64P144M120SF5RM Rev. 2 (RM)."""
