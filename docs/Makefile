# Build the documentation: `make -C docs html` (fast examples) or `make -C docs html-full`.
SPHINXBUILD ?= sphinx-build
SPHINXOPTS  ?= -W --keep-going
BUILDDIR    ?= _build

.PHONY: html html-full html-noplot clean

html:
	PIESN_EXAMPLES_FAST=1 $(SPHINXBUILD) $(SPHINXOPTS) -b html . $(BUILDDIR)/html

html-full:
	$(SPHINXBUILD) $(SPHINXOPTS) -b html . $(BUILDDIR)/html

html-noplot:
	PIESN_DOCS_NO_GALLERY=1 $(SPHINXBUILD) $(SPHINXOPTS) -b html . $(BUILDDIR)/html

clean:
	rm -rf $(BUILDDIR) auto_examples generated sg_execution_times.rst
