# Equivalent to tasks.py (which needs only python3).
.PHONY: demo test bench lint setup
demo:
	python3 tasks.py demo
test:
	python3 tasks.py test
bench:
	python3 tasks.py bench
lint:
	python3 tasks.py lint
setup:
	python3 tasks.py setup
