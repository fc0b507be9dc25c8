"""pneumatics_modelica_export"""
