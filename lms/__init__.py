"""The SOE learning management system: the Django project and its apps."""
