"""The symbolic toolkit: any nonholonomic system of form (1) -> integrability, reduction, generated code, plants."""
