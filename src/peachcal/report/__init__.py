"""What people look at: figures (matplotlib, imported lazily, no pyplot state) and
Markdown reports, rendered from the documents and tables the layers below produce.
``files`` holds the render hooks the box run and close-loop call."""
