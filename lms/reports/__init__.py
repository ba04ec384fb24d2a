"""PDF documents (reportlab): the attempt report and the certificate, built from plain data."""
