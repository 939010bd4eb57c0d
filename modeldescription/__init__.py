"""modelDescription.xml (FMI 2.0 and 3.0) from the interface specs: writers, validation and docs tables."""
from .docs import ports_markdown
from .validation import fmu_problems, schema_problems, spec_problems
from .writer import model_description_xml

__all__ = ["model_description_xml", "schema_problems", "spec_problems", "fmu_problems", "ports_markdown"]
