"""Step-response metrics, tables, figures and the physical-limit bound."""
