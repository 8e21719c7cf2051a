"""The FRDM-K64F board twin: build/k64f/firmware.elf executed unchanged on an emulated Cortex-M4F
(unicorn) with register-level models of the peripherals and devices it uses. See
firmware/board/k64f/README.md ("Board twin")."""
