"""modelDescription.xml (FMI 2.0 and 3.0) from the interface specs: writers, validation and docs tables."""
from grindfmu.modeldescription.docs import ports_markdown
from grindfmu.modeldescription.fmi2 import model_description_xml
from grindfmu.modeldescription.validation import fmu_problems, schema_problems, spec_problems

__all__ = ["model_description_xml", "schema_problems", "spec_problems", "fmu_problems", "ports_markdown"]
