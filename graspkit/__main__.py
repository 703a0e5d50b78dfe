from graspkit.cli import main

main()
