"""The specs shipped with the built-in plugins (data only: ``*.stl``).

This folder is installed as the data package ``stl_adversarial_plugins.specs``; plugins find
their specs with :func:`stl_adversarial_plugins.spec_file`, which reads them through
``importlib.resources`` from here in the source tree and from the installed package alike.
"""
